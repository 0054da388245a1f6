"""Unit tests of the ROS-free state machine executor (no master)."""
import logging
import threading
import time

import pytest

from vs_grasping.executive.state_machine import (CallbackState, ExecutionContext, Preempted,
                                                 State, StateMachine, StateTimeout, UserData)


class FakeClock:
    """Injected clock (s) whose sleep advances time instantly."""

    def __init__(self):
        self.t = 0.0
        self.sleeps = []

    def __call__(self):
        return self.t

    def sleep(self, dt):
        self.sleeps.append(dt)
        self.t += dt


def cb(fn=None, outcomes=("ok",), **kw):
    return CallbackState(fn or (lambda ud, ctx: outcomes[0]), outcomes, **kw)


def machine(outcomes=("done", "aborted", "preempted"), clock=None, **kw):
    clock = clock or FakeClock()
    return StateMachine(outcomes, clock=clock, sleep=clock.sleep, **kw)


class Advance(State):
    """Advances the fake clock by dt (as if working), then returns outcome."""

    def __init__(self, clock, dt, outcome="ok", **kw):
        kw.setdefault("outcomes", (outcome,))
        super().__init__(**kw)
        self.clock, self.dt, self.outcome = clock, dt, outcome

    def execute(self, ud, ctx):
        self.clock.t += self.dt
        return self.outcome


# ---- basic runs ------------------------------------------------------------------------------
def test_linear_run_userdata_and_history():
    clock = FakeClock()

    def a(ud, ctx):
        clock.t += 0.5
        ud["x"] = 41
        return "ok"

    def b(ud, ctx):
        ud["y"] = ud["x"] + 1
        return "ok"
    sm = machine(clock=clock)
    sm.add("A", cb(a, output_keys=("x",)), {"ok": "B"})
    sm.add("B", cb(b, input_keys=("x",), output_keys=("y",)), {"ok": "C"})
    sm.add("C", Advance(clock, 0.25, outcome="finished"), {"finished": "done"})
    ud = UserData()
    assert sm.execute(ud) == "done"
    assert ud["x"] == 41 and ud["y"] == 42
    assert [(n, o) for n, o, _ in sm.history] == [("A", "ok"), ("B", "ok"), ("C", "finished")]
    assert [round(s, 6) for _, _, s in sm.history] == [0.5, 0.0, 0.25]
    assert sm.active_state is None


def test_branching_loop_and_dict_userdata_is_written():
    sm = machine()

    def attempt(ud, ctx):
        ud["tries"] = ud.get("tries", 0) + 1
        return "ok" if ud["tries"] >= 3 else "retry"
    sm.add("TRY", cb(attempt, ("ok", "retry"), output_keys=("tries",)),
           {"ok": "done", "retry": "TRY"})
    d = {}
    assert sm.execute(d) == "done"
    assert d == {"tries": 3}
    assert [o for _, o, _ in sm.history] == ["retry", "retry", "ok"]


def test_undeclared_outcome_is_value_error_naming_state_and_outcome():
    sm = machine()
    sm.add("BAD", cb(lambda ud, ctx: "nope", ("ok", "aborted")),
           {"ok": "done", "aborted": "aborted"})
    with pytest.raises(ValueError, match=r"BAD.*nope"):
        sm.execute()


def test_transition_callback_order_and_logging():
    clock = FakeClock()
    records = []

    class ListHandler(logging.Handler):
        def emit(self, record):
            records.append((record.levelno, record.getMessage()))
    log = logging.getLogger("test_state_machine.callback")
    log.propagate = False
    log.setLevel(logging.DEBUG)
    log.addHandler(ListHandler())
    sm = machine(clock=clock, logger=log)
    sm.add("A", cb(), {"ok": "B"}).add("B", cb(outcomes=("fine",)), {"fine": "done"})
    calls = []
    sm.set_transition_callback(lambda f, o, t, ud: calls.append((f, o, t)))
    assert sm.execute() == "done"
    assert calls == [(None, None, "A"), ("A", "ok", "B"), ("B", "fine", "done")]
    infos = [m for lvl, m in records if lvl == logging.INFO]
    assert len(infos) == 2 and "A" in infos[0] and "B" in infos[0] and "done" in infos[1]


# ---- nesting ---------------------------------------------------------------------------------
def test_nested_machine_names_clock_userdata_and_callback():
    clock = FakeClock()

    def bad_clock():
        raise AssertionError("the inner machine must use the outer clock")
    inner = StateMachine(("closed", "aborted", "preempted"), input_keys=("width",),
                         output_keys=("grip",), clock=bad_clock, sleep=None)
    seen = {}

    def close(ud, ctx):
        seen["name"] = ctx.state_name
        seen["active"] = outer.active_state
        ctx.sleep(0.2)
        ud["grip"] = ud["width"] * 2
        return "ok"
    inner.add("CLOSE", cb(close, input_keys=("width",), output_keys=("grip",)), {"ok": "closed"})
    inner_calls = []
    inner.set_transition_callback(lambda f, o, t, ud: inner_calls.append((f, o, t)))
    outer = machine(clock=clock)
    outer.add("PREP", cb(lambda ud, ctx: (ud.__setitem__("width", 3), "ok")[1],
                         output_keys=("width",)), {"ok": "GRASP"})
    outer.add("GRASP", inner, {"closed": "done", "aborted": "aborted", "preempted": "preempted"})
    ud = UserData()
    assert outer.execute(ud) == "done"
    assert ud["grip"] == 6
    assert seen == {"name": "GRASP/CLOSE", "active": "GRASP/CLOSE"}
    assert clock.t == pytest.approx(0.2)
    assert inner_calls == [(None, None, "GRASP/CLOSE"), ("GRASP/CLOSE", "ok", "closed")]
    assert [(n, o) for n, o, _ in outer.history] == [("PREP", "ok"), ("GRASP", "closed")]
    assert inner.history[0][:2] == ("GRASP/CLOSE", "ok")


def test_nested_machine_userdata_is_restricted_by_its_keys():
    inner = StateMachine(("done",))     # declares no keys: its states cannot see 'secret'
    inner.add("PEEK", cb(lambda ud, ctx: (ud["secret"], "ok")[1], input_keys=("secret",)),
              {"ok": "done"})
    outer = machine()
    outer.add("IN", inner, {"done": "done"})
    with pytest.raises(KeyError, match="secret"):
        outer.execute({"secret": 1})


# ---- preemption ------------------------------------------------------------------------------
def test_preempt_between_states_from_another_thread():
    started, go = threading.Event(), threading.Event()
    ran_b = []

    def a(ud, ctx):         # does not look at ctx: the machine must stop after it
        started.set()
        assert go.wait(5.0)
        return "ok"
    sm = StateMachine(("done", "preempted"))
    sm.add("A", cb(a), {"ok": "B"}).add("B", cb(lambda ud, ctx: ran_b.append(1) or "ok"),
                                        {"ok": "done"})

    def other():
        assert started.wait(5.0)
        sm.request_preempt()
        go.set()
    th = threading.Thread(target=other)
    th.start()
    assert sm.execute() == "preempted"
    th.join()
    assert ran_b == []
    assert sm.history[-1][:2] == ("A", "ok")
    assert not sm.preempt_requested()     # serviced / dropped when execute returned


def test_preempt_inside_state_from_another_thread_machine_returns_preempted():
    started = threading.Event()

    def spin(ud, ctx):
        started.set()
        while True:
            ctx.sleep(0.01)
    sm = StateMachine(("done", "preempted"))
    sm.add("SPIN", cb(spin), {"ok": "done"})
    th = threading.Thread(target=lambda: (started.wait(5.0), sm.request_preempt()))
    th.start()
    t0 = time.monotonic()
    assert sm.execute() == "preempted"
    th.join()
    assert time.monotonic() - t0 < 3.0
    assert sm.history == [("SPIN", "preempted", pytest.approx(sm.history[0][2]))]


def test_preempted_state_outcome_is_mapped_and_cleanup_state_runs():
    started = threading.Event()

    def servo(ud, ctx):
        started.set()
        while True:
            ctx.check()
            time.sleep(0.005)
    inner = StateMachine(("done", "preempted"))
    inner.add("SERVO", cb(servo, ("ok", "preempted")), {"ok": "done", "preempted": "STOP"})
    stopped = []
    inner.add("STOP", cb(lambda ud, ctx: stopped.append(ctx.preempt_requested()) or "stopped",
                         ("stopped",)), {"stopped": "preempted"})
    outer = StateMachine(("done", "cancelled"))
    outer.add("GRASP", inner, {"done": "done", "preempted": "cancelled"})
    th = threading.Thread(target=lambda: (started.wait(5.0), outer.request_preempt()))
    th.start()
    assert outer.execute() == "cancelled"
    th.join()
    assert stopped == [False]       # the request was serviced before the clean-up state ran
    assert [(n, o) for n, o, _ in inner.history] == [("GRASP/SERVO", "preempted"),
                                                     ("GRASP/STOP", "stopped")]


def test_preempt_without_preempted_outcome_is_runtime_error():
    sm = StateMachine(("done",))
    sm.add("A", cb(lambda ud, ctx: sm.request_preempt() or "ok"), {"ok": "done"})
    with pytest.raises(RuntimeError, match="preempted"):
        sm.execute()


def test_ctx_sleep_slices_and_raises_preempted():
    clock = FakeClock()
    flag = threading.Event()
    ctx = ExecutionContext("S", clock, clock.sleep, preempt_flags=(flag,))
    ctx.sleep(0.12, slice_s=0.05)
    assert clock.sleeps == pytest.approx([0.05, 0.05, 0.02])
    assert ctx.elapsed() == pytest.approx(0.12)
    flag.set()
    with pytest.raises(Preempted):
        ctx.sleep(1.0)
    assert clock.t == pytest.approx(0.12)


# ---- timeouts --------------------------------------------------------------------------------
def test_timeout_raised_in_state_gives_timeout_outcome():
    clock = FakeClock()
    rem = []

    def wait(ud, ctx):
        while True:
            rem.append(ctx.remaining())
            ctx.check_timeout()
            ctx.sleep(0.25)
    sm = machine(("done", "failed"), clock=clock)
    sm.add("WAIT", cb(wait, ("ok", "timeout"), timeout=1.0), {"ok": "done", "timeout": "failed"})
    ud = UserData()
    assert sm.execute(ud) == "failed"
    assert sm.history[0][1] == "timeout"
    assert rem[:2] == pytest.approx([1.0, 0.75]) and len(rem) == 5
    assert "WAIT" in ud["error"]


def test_state_finishing_late_without_raising_is_timeout():
    clock = FakeClock()
    sm = machine(("done", "late"), clock=clock)
    sm.add("SLOW", Advance(clock, 2.0, outcomes=("ok", "timeout"), timeout=1.0),
           {"ok": "done", "timeout": "late"})
    assert sm.execute() == "late"


def test_timeout_falls_back_to_aborted_then_runtime_error():
    clock = FakeClock()
    sm = machine(("done", "aborted"), clock=clock)
    sm.add("SLOW", Advance(clock, 2.0, outcomes=("ok", "aborted"), timeout=1.0),
           {"ok": "done", "aborted": "aborted"})
    ud = UserData()
    assert sm.execute(ud) == "aborted"
    assert "SLOW" in ud["error"]
    sm2 = machine(("done",), clock=clock)
    sm2.add("SLOW", Advance(clock, 2.0, timeout=1.0), {"ok": "done"})
    with pytest.raises(RuntimeError, match="SLOW"):
        sm2.execute()


def test_machine_timeout_bounds_its_states_nested_and_top_level():
    clock = FakeClock()
    inner = StateMachine(("done", "timeout"), timeout=1.0)
    rem = []
    inner.add("A", cb(lambda ud, ctx: rem.append(ctx.remaining()) or clock.sleep(0.6) or "ok"),
              {"ok": "B"})
    inner.add("B", cb(lambda ud, ctx: rem.append(ctx.remaining()) or clock.sleep(0.6) or "ok"),
              {"ok": "C"})
    ran_c = []
    inner.add("C", cb(lambda ud, ctx: ran_c.append(1) or "ok"), {"ok": "done"})
    outer = machine(("ok", "slow"), clock=clock)
    outer.add("IN", inner, {"done": "ok", "timeout": "slow"})
    assert outer.execute() == "slow"
    assert rem == pytest.approx([1.0, 0.4]) and ran_c == []
    top = machine(("done", "timeout"), clock=clock, timeout=1.0)
    top.add("A", Advance(clock, 0.6), {"ok": "B"}).add("B", Advance(clock, 0.6), {"ok": "C"})
    top.add("C", cb(lambda ud, ctx: ran_c.append(1) or "ok"), {"ok": "done"})
    assert top.execute() == "timeout" and ran_c == []


def test_check_timeout_names_expired_enclosing_state():
    clock = FakeClock()
    outer_ctx = ExecutionContext("GRASP", clock, clock.sleep, timeout=1.0)
    ctx = ExecutionContext("GRASP/CLOSE", clock, clock.sleep, timeout=5.0, parent=outer_ctx)
    clock.t = 1.5
    assert ctx.expired()
    with pytest.raises(StateTimeout) as e:
        ctx.check()
    assert e.value.state_name == "GRASP"


# ---- exceptions ------------------------------------------------------------------------------
def test_exception_with_aborted_stores_error_even_if_not_writable():
    def boom(ud, ctx):
        raise IOError("gripper driver gone")
    sm = machine()
    sm.add("CLOSE", cb(boom, ("ok", "aborted")), {"ok": "done", "aborted": "aborted"})
    ud = UserData()
    assert sm.execute(ud) == "aborted"
    assert "gripper driver gone" in ud["error"] and "OSError" in ud["error"]
    assert sm.history[0][:2] == ("CLOSE", "aborted")


def test_exception_without_aborted_is_reraised():
    def boom(ud, ctx):
        raise ZeroDivisionError("x")
    sm = machine()
    sm.add("A", cb(boom), {"ok": "done"})
    with pytest.raises(ZeroDivisionError):
        sm.execute()
    assert sm.active_state is None


# ---- userdata keys ---------------------------------------------------------------------------
@pytest.mark.parametrize("action", ["read", "get", "contains", "write"])
def test_userdata_key_checks_name_state_and_key(action):
    def use(ud, ctx):
        if action == "read":
            ud["hidden"]
        elif action == "get":
            ud.get("hidden", 0)
        elif action == "contains":
            "hidden" in ud
        else:
            ud["readonly"] = 2
        return "ok"
    sm = machine()
    # declares 'aborted': programming errors must still propagate
    sm.add("USE", cb(use, ("ok", "aborted"), input_keys=("readonly",)),
           {"ok": "done", "aborted": "aborted"})
    with pytest.raises(KeyError) as e:
        sm.execute({"hidden": 1, "readonly": 1})
    key = "readonly" if action == "write" else "hidden"
    assert "USE" in str(e.value) and key in str(e.value)


def test_userdata_view_allows_declared_keys():
    def use(ud, ctx):
        ud["out"] = ud["a"] + ud.get("missing_out", 10)
        assert "a" in ud and set(ud.keys()) == {"a", "out"}
        assert ud.as_dict() == {"a": 1, "out": 11}
        return "ok"
    sm = machine()
    sm.add("USE", cb(use, input_keys=("a",), output_keys=("out", "missing_out")), {"ok": "done"})
    ud = UserData(a=1, other=5)
    assert sm.execute(ud) == "done"
    assert ud.as_dict() == {"a": 1, "other": 5, "out": 11}


# ---- validation ------------------------------------------------------------------------------
def test_validate_errors_name_the_bad_name():
    with pytest.raises(ValueError, match="no states"):
        machine().validate()
    sm = machine()
    sm.add("A", cb(outcomes=("ok", "fail")), {"ok": "done"})
    with pytest.raises(ValueError, match=r"'A'.*'fail'"):
        sm.validate()
    sm = machine()
    sm.add("A", cb(), {"ok": "NOWHERE"})
    with pytest.raises(ValueError, match="NOWHERE"):
        sm.validate()
    sm = machine()
    sm.add("A", cb(), {"ok": "done"}).add("A", cb(), {"ok": "done"})
    with pytest.raises(ValueError, match="duplicate.*'A'"):
        sm.validate()
    sm = machine()
    sm.add("A", cb(), {"ok": "done", "typo": "done"})
    with pytest.raises(ValueError, match="typo"):
        sm.validate()
    inner = StateMachine(("x",))
    inner.add("DEEP", cb(), {"ok": "LOST"})
    sm = machine()
    sm.add("IN", inner, {"x": "done"})
    with pytest.raises(ValueError, match="IN.*DEEP.*LOST"):
        sm.validate()


def test_execute_validates_before_running_anything():
    ran = []
    sm = machine()
    sm.add("A", cb(lambda ud, ctx: ran.append(1) or "ok"), {"ok": "B"})
    sm.add("B", cb(outcomes=("ok", "unmapped")), {"ok": "done"})
    with pytest.raises(ValueError, match="unmapped"):
        sm.execute()
    assert ran == []


def test_state_init_keeps_class_attributes():
    class S(State):
        outcomes = ("a", "b")
        input_keys = ("k",)
        timeout = 2.0
    s = S(output_keys=("o",))
    assert (s.outcomes, s.input_keys, s.output_keys, s.timeout) == (("a", "b"), ("k",), ("o",), 2.0)
    assert S(outcomes=("c",), timeout=3).outcomes == ("c",) and S(timeout=3).timeout == 3.0
    with pytest.raises(NotImplementedError):
        State(("x",)).execute(UserData(), None)


def test_request_before_execute_preempts_first_state_late_request_is_dropped():
    seen = []
    sm = StateMachine(("done", "preempted"))
    sm.add("A", cb(lambda ud, ctx: seen.append(ctx.preempt_requested()) or "ok"), {"ok": "done"})
    sm.request_preempt()
    assert sm.execute() == "preempted" and seen == [True]
    # a request arriving after the last state ended (here: from the final callback) is dropped
    sm.set_transition_callback(lambda f, o, t, ud: t == "done" and sm.request_preempt())
    assert sm.execute() == "done"
    assert not sm.preempt_requested()
    sm.set_transition_callback(None)
    assert sm.execute() == "done" and seen == [True, False, False]


def test_nested_machine_logs_through_outer_injected_logger():
    records = []

    class ListHandler(logging.Handler):
        def emit(self, record):
            records.append(record.getMessage())
    log = logging.getLogger("test_state_machine.nested_log")
    log.propagate = False
    log.setLevel(logging.INFO)
    log.addHandler(ListHandler())
    inner = StateMachine(("x",))
    inner.add("DEEP", cb(), {"ok": "x"})
    outer = machine(("done",), logger=log)
    outer.add("IN", inner, {"x": "done"})
    assert outer.execute() == "done"
    assert any("IN/DEEP" in m for m in records) and any(m.startswith("IN:") for m in records)
