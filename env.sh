# shellcheck shell=bash
# Gives this shell the pneumatic_axis environment:   source env.sh
#
# Uses the system ROS 2 Jazzy when tools/setup.sh found one, else the ROS 2 wheels in .venv;
# then the workspace's install/. DDS discovery stays on this machine unless you set
# ROS_AUTOMATIC_DISCOVERY_RANGE yourself. Where no `ros2` command exists (the wheels have
# none) tools/ros2-shim provides `ros2 run`; a real ros2 is never shadowed.
_pa_root=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)
if [ ! -x "$_pa_root/.venv/bin/python" ]; then
  echo "env.sh: no .venv yet; run 'make setup' (or 'make demo' / 'make test') first" >&2
else
  _pa_mode=$(cat "$_pa_root/.venv/.pneumatic_axis_mode" 2>/dev/null || echo wheels)
  if [ "$_pa_mode" = system ] && [ "${ROS_DISTRO:-}" != jazzy ]; then
    # shellcheck disable=SC1090
    source "$(cat "$_pa_root/.venv/.pneumatic_axis_system_setup")"
  fi
  case ":$PATH:" in *":$_pa_root/.venv/bin:"*) ;; *) export PATH="$_pa_root/.venv/bin:$PATH" ;; esac
  export VIRTUAL_ENV="$_pa_root/.venv"
  if [ "$_pa_mode" = wheels ]; then
    # The wheels' own bootstrapper re-executes every Python start with LD_LIBRARY_PATH set;
    # setting it here once avoids that second start.
    _pa_site=$("$_pa_root/.venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
    _pa_libs="$_pa_root/.venv/lib"
    for _pa_d in "$_pa_site"/ros_*.libs; do [ -d "$_pa_d" ] && _pa_libs="$_pa_libs:$_pa_d"; done
    case ":${LD_LIBRARY_PATH:-}:" in *":$_pa_root/.venv/lib:"*) ;; *) export LD_LIBRARY_PATH="$_pa_libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" ;; esac
    export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
    case ":${AMENT_PREFIX_PATH:-}:" in *":$_pa_root/.venv:"*) ;; *) export AMENT_PREFIX_PATH="$_pa_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;; esac
    export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
    unset _pa_site _pa_libs _pa_d
  fi
  if [ "${1:-}" != --no-install ] && [ -f "$_pa_root/install/local_setup.bash" ]; then
    # shellcheck disable=SC1091
    source "$_pa_root/install/local_setup.bash"
  fi
  export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
  if ! command -v ros2 >/dev/null 2>&1; then
    export PATH="$_pa_root/tools/ros2-shim:$PATH"
  fi
  unset _pa_mode
fi
unset _pa_root
