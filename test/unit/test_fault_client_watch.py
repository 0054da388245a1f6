"""nodes.client_watch: an action goal's client is gone when the master forgets it, knows it at
another URI (restarted), or its URI refuses (killed). A fake master, real XML-RPC servers."""
import threading
import time
from xmlrpc.server import SimpleXMLRPCServer

import rosgraph

from vs_grasping.nodes import client_watch as cw


def serve():
    """An XML-RPC server with getPid on a free loopback port: (server, uri)."""
    server = SimpleXMLRPCServer(("127.0.0.1", 0), logRequests=False, allow_none=True)
    server.register_function(lambda caller: [1, "", 1234], "getPid")
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, "http://127.0.0.1:%d/" % server.server_address[1]


class FakeMaster:
    def __init__(self, nodes):
        self.nodes = nodes

    def lookupNode(self, name):
        if name not in self.nodes:
            raise rosgraph.MasterError("unknown node [%s]" % name)
        return self.nodes[name]


def watch(nodes):
    w = cw.ClientWatch(interval=0.0)
    w.master = FakeMaster(nodes)
    return w


def test_caller_of_goal_ids():
    assert cw.caller_of("/grasp_manager-3-12.500") == "/grasp_manager"      # rospy
    assert cw.caller_of("/ns/planner-1-7.000000000") == "/ns/planner"       # roscpp
    assert cw.caller_of("") == "" and cw.caller_of("goal") == ""
    assert cw.caller_of("noslash-1-2.0") == ""


def test_alive_then_killed():
    server, uri = serve()
    w = watch({"/client": uri})
    goal = "/client-1-1.000"
    assert w.gone(goal) == ""
    assert w.gone(goal) == ""                      # answers getPid
    server.shutdown()
    server.server_close()                          # the port refuses now, as a killed node's
    why = w.gone(goal)
    assert "does not answer" in why and "/client" in why
    assert w.gone(goal) == why                     # stays gone


def test_left_the_master_or_restarted():
    _, uri = serve()
    nodes = {"/client": uri}
    w = watch(nodes)
    assert w.gone("/client-1-1.000") == ""
    del nodes["/client"]
    assert "left the master" in w.gone("/client-1-1.000")
    _, uri2 = serve()
    nodes["/client"] = uri
    w2 = watch(nodes)
    assert w2.gone("/client-2-2.000") == ""
    nodes["/client"] = uri2                        # a new process under the same name
    assert "restarted" in w2.gone("/client-2-2.000")


def test_a_new_goal_is_judged_afresh_and_unknown_ids_never_stop_a_goal():
    _, uri = serve()
    nodes = {"/a": uri}
    w = watch(nodes)
    del nodes["/a"]
    assert w.gone("/a-1-1.0") == ""                # unknown at the start: cannot be told
    nodes["/a"] = uri
    assert w.gone("/a-2-1.5") == ""
    assert w.gone("not-an-actionlib-id") == ""


def test_checks_at_most_every_interval():
    server, uri = serve()
    w = cw.ClientWatch(interval=30.0)
    w.master = FakeMaster({"/c": uri})
    assert w.gone("/c-1-1.0") == ""
    server.shutdown()
    server.server_close()
    t0 = time.monotonic()
    assert w.gone("/c-1-1.0") == ""                # not checked again before 30 s
    assert time.monotonic() - t0 < 0.5
