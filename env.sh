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
# ROS 1 has no authentication: whoever reaches a node's port can command the arm. Keep the master
# and every node on loopback unless the user chose a network (ROS_IP or ROS_HOSTNAME set; README:
# "Opening the stack to a robot network"). ROS_IP=127.0.0.1 binds rospy and roscpp's TCPROS there.
if [ -z "${ROS_IP:-}" ] && [ -z "${ROS_HOSTNAME:-}" ]; then
  export ROS_IP=127.0.0.1
fi
# roscpp's XML-RPC server ignores ROS_IP (xmlrpcpp binds every interface); this preload binds it
# under roscpp's own rule, so it does nothing where ROS_IP/ROS_HOSTNAME name a real address.
_vs_lib="$_vs_root/build/devel/lib/libvs_grasping_xmlrpc_loopback.so"
if [ -f "$_vs_lib" ]; then
  case ":${LD_PRELOAD:-}:" in
    *":$_vs_lib:"*) ;;
    *) export LD_PRELOAD="$_vs_lib${LD_PRELOAD:+:$LD_PRELOAD}" ;;
  esac
fi
unset _vs_root _vs_lib
