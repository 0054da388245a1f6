"""vs_grasping.loopback and the XML-RPC preload library without a master: the environment that
keeps ROS on loopback, /proc's listening sockets, and the library's bind under each setting."""
import ctypes
import os
import socket
import subprocess

import pytest

from vs_grasping import PACKAGE_ROOT
from vs_grasping.loopback import (LOOPBACK_IP, Listener, is_loopback, listening_sockets,
                                  loopback_env, names_loopback, parse_proc_net_tcp,
                                  preload_library, process_tree)

PROC_TCP = """  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode
   0: 0100007F:2DDF 00000000:0000 0A 00000000:00000000 00:00000000 00000000     0        0 1001 1 0
   1: 00000000:8F0B 00000000:0000 0A 00000000:00000000 00:00000000 00000000     0        0 1002 1 0
   2: 0100007F:A1B2 0100007F:2DDF 01 00000000:00000000 00:00000000 00000000     0        0 1003 1 0
"""
PROC_TCP6 = """  sl  local_address                         remote_address                        st
   0: 00000000000000000000000001000000:1F90 00000000000000000000000000000000:0000 0A 0:0 0:0 0 0 0 2001 1
   1: 00000000000000000000000000000000:1F91 00000000000000000000000000000000:0000 0A 0:0 0:0 0 0 0 2002 1
"""


def test_proc_net_tcp_is_parsed():
    assert parse_proc_net_tcp(PROC_TCP) == {1001: ("127.0.0.1", 11743), 1002: ("0.0.0.0", 36619)}
    assert parse_proc_net_tcp(PROC_TCP6) == {2001: ("::1", 8080), 2002: ("::", 8081)}


def test_what_counts_as_loopback():
    assert is_loopback("127.0.0.1") and is_loopback("127.1.2.3") and is_loopback("::1")
    assert is_loopback("::ffff:127.0.0.1")
    assert not is_loopback("0.0.0.0") and not is_loopback("::") and not is_loopback("10.0.0.5")
    assert str(Listener(7, "servo_node", "::", 40000)) == "servo_node (pid 7) on [::]:40000"


def test_this_process_listening_sockets_are_found():
    lo, anyaddr = socket.socket(), socket.socket()
    try:
        lo.bind(("127.0.0.1", 0))
        anyaddr.bind(("0.0.0.0", 0))
        for s in (lo, anyaddr):
            s.listen(1)
        found = {(s.address, s.port) for s in listening_sockets([os.getpid()])}
        assert ("127.0.0.1", lo.getsockname()[1]) in found
        assert ("0.0.0.0", anyaddr.getsockname()[1]) in found
    finally:
        lo.close()
        anyaddr.close()
    child = subprocess.Popen(["sleep", "30"])
    try:
        assert {os.getpid(), child.pid} <= set(process_tree(os.getpid()))
    finally:
        child.kill()
        child.wait()


def test_loopback_env_defaults_only_where_the_user_chose_nothing():
    env = loopback_env({"PATH": "/bin"})
    assert env["ROS_IP"] == LOOPBACK_IP and names_loopback(env)
    assert loopback_env({"ROS_IP": "192.168.1.20"})["ROS_IP"] == "192.168.1.20"
    assert "ROS_IP" not in loopback_env({"ROS_HOSTNAME": "robot.local"})
    forced = loopback_env({"ROS_IP": "192.168.1.20", "ROS_HOSTNAME": "robot"}, force=True)
    assert forced["ROS_IP"] == LOOPBACK_IP and "ROS_HOSTNAME" not in forced
    assert names_loopback({"ROS_HOSTNAME": "localhost"})
    assert not names_loopback({"ROS_IP": "10.0.0.2"}) and not names_loopback({})


def built_library():
    """The preload library make build made (make test always builds first: missing fails)."""
    lib = preload_library({})
    assert lib is not None, "libvs_grasping_xmlrpc_loopback.so not found (run make build)"
    return lib


def test_the_preload_library_goes_first_on_ld_preload_once():
    lib = built_library()
    env = loopback_env({"LD_PRELOAD": "/x/other.so"})
    assert env["LD_PRELOAD"] == lib + ":/x/other.so"
    assert loopback_env(env)["LD_PRELOAD"] == env["LD_PRELOAD"]


@pytest.mark.parametrize("setting, family, expected", [
    ({"ROS_IP": "127.0.0.1"}, socket.AF_INET, "127.0.0.1"),
    ({"ROS_HOSTNAME": "localhost"}, socket.AF_INET, "127.0.0.1"),
    ({"ROS_IP": "127.0.0.1"}, socket.AF_INET6, "::1"),
    ({"ROS_IP": "192.168.1.20"}, socket.AF_INET, "0.0.0.0"),    # opened for a robot network
    ({}, socket.AF_INET, "0.0.0.0"),                            # roscpp's own default
])
def test_the_library_binds_xmlrpcpp_sockets_by_roscpps_rule(setting, family, expected,
                                                           monkeypatch):
    # the symbol libxmlrpcpp calls: bool XmlRpc::XmlRpcSocket::bind(int fd, int port)
    bind = ctypes.CDLL(built_library())._ZN6XmlRpc12XmlRpcSocket4bindEii
    bind.restype, bind.argtypes = ctypes.c_bool, [ctypes.c_int, ctypes.c_int]
    monkeypatch.delenv("ROS_IP", raising=False)
    monkeypatch.delenv("ROS_HOSTNAME", raising=False)
    for k, v in setting.items():
        monkeypatch.setenv(k, v)
    s = socket.socket(family, socket.SOCK_STREAM)
    try:
        assert bind(s.fileno(), 0)
        assert s.getsockname()[0] == expected and s.getsockname()[1] > 0
    finally:
        s.close()


def test_env_sh_defaults_ros_ip_unless_the_user_set_one():
    built_library()
    script = os.path.join(PACKAGE_ROOT, "env.sh")

    def sourced(prefix):
        out = subprocess.run(["bash", "-c", prefix + ' source "%s" >/dev/null && echo '
                              '"$ROS_IP|${ROS_HOSTNAME:-}|$LD_PRELOAD"' % script],
                             capture_output=True, text=True, timeout=60,
                             env={k: v for k, v in os.environ.items()
                                  if k not in ("ROS_IP", "ROS_HOSTNAME", "LD_PRELOAD")})
        assert out.returncode == 0, out.stderr
        return out.stdout.strip().split("|")
    ip, host, preload = sourced("")
    assert (ip, host) == ("127.0.0.1", "") and preload.endswith("xmlrpc_loopback.so")
    assert sourced("export ROS_IP=10.1.2.3;")[:2] == ["10.1.2.3", ""]
    assert sourced("export ROS_HOSTNAME=robot;")[:2] == ["", "robot"]
    ip, _, preload = sourced("source %s >/dev/null;" % script)    # sourced twice: one entry
    assert preload.count("xmlrpc_loopback.so") == 1
