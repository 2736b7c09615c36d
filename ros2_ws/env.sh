# Source me: the gt environment (venv + ROS 2 wheels + the built workspace).
# shellcheck shell=bash
_gt_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck disable=SC1091
source "$_gt_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
# shellcheck disable=SC1091
source "$_gt_root/ros2_ws/install/setup.bash"
export GT_ROOT="$_gt_root"
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
export RCUTILS_COLORIZED_OUTPUT="${RCUTILS_COLORIZED_OUTPUT:-0}"
unset _gt_root
