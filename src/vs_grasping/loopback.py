"""Keeping the ROS graph on loopback (ROS-free): the environment that does it, and what a set of
processes listens on.

ROS 1 has no authentication: whoever reaches a node's port can publish joint velocities or call
/grasp_object. So by default (env.sh, `make demo`, `make test`, the benchmark workers) the master
and every node bind to 127.0.0.1 only:

- `ROS_IP=127.0.0.1`: rospy (master, roslaunch, every Python node) binds its XML-RPC and TCPROS
  servers to it (rosgraph.network.get_bind_address), roscpp its TCPROS server
  (ros::Transport::isOnlyLocalhostAllowed), and both advertise 127.0.0.1 in their URIs, so no
  name lookup is needed. `ROS_HOSTNAME=localhost` binds the same but advertises "localhost".
- roscpp's XML-RPC server ignores both (xmlrpcpp binds INADDR_ANY), so
  libvs_grasping_xmlrpc_loopback.so is preloaded (LD_PRELOAD) to bind it to loopback under
  the same rule (src/xmlrpc_loopback/xmlrpc_loopback.c).

A user who sets ROS_IP or ROS_HOSTNAME to a real address opens the graph to that network
(README: "Opening the stack to a robot network"); `loopback_env` leaves such a setting alone
unless forced.
"""
import ipaddress
import os
from typing import Dict, Iterable, List, NamedTuple, Optional

from vs_grasping import PACKAGE_ROOT

LOOPBACK_IP = "127.0.0.1"
PRELOAD_LIBRARY = "libvs_grasping_xmlrpc_loopback.so"


def preload_library(env: Optional[Dict[str, str]] = None) -> Optional[str]:
    """Path of the built libvs_grasping_xmlrpc_loopback.so, or None: the package's build/devel,
    then the library folders of the sourced workspaces (LD_LIBRARY_PATH, CMAKE_PREFIX_PATH)."""
    env = os.environ if env is None else env
    # the checkout's build/ (the catkin source space links each entry of the checkout: follow
    # package.xml's link, as build/ may not have existed when the links were made)
    checkout = os.path.dirname(os.path.realpath(os.path.join(PACKAGE_ROOT, "package.xml")))
    dirs = [os.path.join(checkout, "build", "devel", "lib"),
            os.path.join(PACKAGE_ROOT, "build", "devel", "lib")]
    dirs += [d for d in env.get("LD_LIBRARY_PATH", "").split(":") if d]
    dirs += [os.path.join(p, "lib") for p in env.get("CMAKE_PREFIX_PATH", "").split(":") if p]
    for d in dirs:
        path = os.path.join(d, PRELOAD_LIBRARY)
        if os.path.isfile(path):
            return os.path.abspath(path)
    return None


def names_loopback(env: Dict[str, str]) -> bool:
    """True when ROS_IP / ROS_HOSTNAME keep roscpp and rospy on loopback (roscpp's rule)."""
    ip, host = env.get("ROS_IP"), env.get("ROS_HOSTNAME")
    return host == "localhost" or (ip is not None and (
        ip in ("localhost", "::1") or ip.startswith("127.")))


def loopback_env(env: Optional[Dict[str, str]] = None, force: bool = False) -> Dict[str, str]:
    """A copy of `env` (default os.environ) in which ROS binds to loopback: ROS_IP=127.0.0.1
    unless the user set ROS_IP or ROS_HOSTNAME (force: always, ROS_HOSTNAME dropped), and the
    XML-RPC preload library first on LD_PRELOAD when it is built. The library itself follows
    ROS_IP / ROS_HOSTNAME, so it is harmless where they open the graph."""
    out = dict(os.environ if env is None else env)
    if force or not (out.get("ROS_IP") or out.get("ROS_HOSTNAME")):
        out.pop("ROS_HOSTNAME", None)
        out["ROS_IP"] = LOOPBACK_IP
    lib = preload_library(out)
    preload = [p for p in out.get("LD_PRELOAD", "").split(":") if p]
    if lib and lib not in preload:
        out["LD_PRELOAD"] = ":".join([lib] + preload)
    return out


# ---------------------------------------------------------------------- what is listening
class Listener(NamedTuple):
    pid: int
    name: str           # the process's comm
    address: str        # "127.0.0.1", "0.0.0.0", "::", "::1", ...
    port: int

    def loopback(self) -> bool:
        return is_loopback(self.address)

    def __str__(self):
        host = "[%s]" % self.address if ":" in self.address else self.address
        return "%s (pid %d) on %s:%d" % (self.name, self.pid, host, self.port)


def is_loopback(address: str) -> bool:
    """127.0.0.0/8, ::1 and IPv4-mapped ::ffff:127.x are loopback; 0.0.0.0 and :: are not."""
    return (address.startswith("127.") or address == "::1"
            or address.lower().startswith("::ffff:127."))


def _hex_address(text: str) -> str:
    """/proc/net/tcp{,6}'s address (32-bit words in host byte order, little-endian) -> text."""
    words = [int(text[i:i + 8], 16) for i in range(0, len(text), 8)]
    raw = b"".join(w.to_bytes(4, "little") for w in words)
    return str(ipaddress.ip_address(raw))


def parse_proc_net_tcp(text: str) -> Dict[int, tuple]:
    """Lines of /proc/net/tcp or tcp6 -> {socket inode: (address, port)} of LISTEN sockets."""
    out = {}
    for line in text.splitlines()[1:]:
        f = line.split()
        if len(f) < 10 or f[3] != "0A":           # 0A = TCP_LISTEN
            continue
        addr, port = f[1].split(":")
        out[int(f[9])] = (_hex_address(addr), int(port, 16))
    return out


def _read(path: str) -> str:
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return ""


def process_tree(root: int) -> List[int]:
    """`root` and all its descendants (from /proc/<pid>/stat's parent pids)."""
    children: Dict[int, List[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            stat = _read("/proc/%s/stat" % entry)
            if stat:
                ppid = int(stat.rsplit(")", 1)[1].split()[1])   # comm may hold spaces
                children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += children.get(pid, [])
    return sorted(out)


def listening_sockets(pids: Iterable[int]) -> List[Listener]:
    """TCP sockets in LISTEN state held by `pids` (IPv4 and IPv6), from /proc (no `ss` needed;
    run as the processes' user or root to see their file descriptors)."""
    listen = {}
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        listen.update(parse_proc_net_tcp(_read(name)))
    out = []
    for pid in pids:
        comm = _read("/proc/%d/comm" % pid).strip()
        fd_dir = "/proc/%d/fd" % pid
        try:
            fds = os.listdir(fd_dir)
        except OSError:                          # gone meanwhile, or not ours
            continue
        for fd in fds:
            try:
                link = os.readlink(os.path.join(fd_dir, fd))
            except OSError:
                continue
            if link.startswith("socket:["):
                inode = int(link[8:-1])
                if inode in listen:
                    out.append(Listener(pid, comm, *listen[inode]))
    return sorted(set(out))
