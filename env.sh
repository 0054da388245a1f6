# Source me (after `make demo` or `make test` built the package) to use vs_grasping like any
# installed ROS package: roslaunch, rosrun, rostest, rosservice.
#   source env.sh
_vs_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
if [ ! -f "$_vs_root/build/devel/setup.bash" ]; then
  echo "vs_grasping: not built yet; run 'make demo' or 'make test' in $_vs_root first" >&2
  return 1 2>/dev/null || exit 1
fi
# Debian's ROS Python modules live in /usr/lib/python3; the venv sees them (system site packages).
source "$_vs_root/.venv/bin/activate"
source "$_vs_root/build/devel/setup.bash"
export ROS_PYTHON_VERSION=3
unset _vs_root
