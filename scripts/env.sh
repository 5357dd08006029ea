# Source this file to get the softfd workspace environment in a bash shell:
# the venv (the ROS 2 "underlay", see ../shared/ENVIRONMENT.md) and, unless
# --underlay-only is given, the colcon install space.
#   source scripts/env.sh
_softfd_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_softfd_venv="${SOFTFD_VENV:-$_softfd_root/.venv}"
if [[ ! -x "$_softfd_venv/bin/python" ]]; then
  echo "softfd: no venv at $_softfd_venv; run ./softfd setup first" >&2
  return 1
fi
export VIRTUAL_ENV="$_softfd_venv"
export PATH="$_softfd_venv/bin:$PATH"
export AMENT_PREFIX_PATH="$_softfd_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_softfd_venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
if [[ "${1:-}" != "--underlay-only" ]]; then
  if [[ ! -f "$_softfd_root/install/setup.bash" ]]; then
    echo "softfd: workspace not built; run ./softfd setup first" >&2
    return 1
  fi
  # colcon's setup scripts read unset variables; relax nounset while sourcing.
  case $- in *u*) set +u; source "$_softfd_root/install/setup.bash"; set -u ;;
             *) source "$_softfd_root/install/setup.bash" ;; esac
fi
unset _softfd_root _softfd_venv
