"""A small, ROS-free hierarchical state machine executor in the spirit of SMACH.

A :class:`State` returns one of its declared ``outcomes``; a :class:`StateMachine` maps each
outcome to the next state or to one of its own outcomes, and is itself a State, so machines nest.
States share a :class:`UserData` blackboard through a per-state view that enforces the declared
``input_keys`` / ``output_keys``. Time, sleeping and logging are injected (``clock``, ``sleep``,
``logger``), so tests run with a fake clock and nodes pass ROS time and rosconsole.

Outcome rules (applied by the machine to the state that just ended):

* returned outcome not in ``state.outcomes``  -> ``ValueError`` (programming error).
* ``Preempted`` raised inside the state -> outcome ``'preempted'``: mapped like any outcome if the
  state declares it, otherwise the machine itself returns ``'preempted'``.
* ``StateTimeout`` raised (``ctx.check_timeout()``), or the state ends after its ``timeout`` without
  raising -> ``'timeout'`` if declared, else ``'aborted'`` if declared, else ``RuntimeError``.
  The reason is stored in ``userdata['error']``.
* any other exception                          -> ``'aborted'`` if declared, with
  ``"<ExceptionType>: <text>"`` in ``userdata['error']`` (written even if the state does not list
  ``'error'`` in its output_keys); otherwise the exception propagates.
* a preemption request still pending when a state ends (with any outcome other than
  ``'preempted'``) -> the machine returns ``'preempted'`` (``RuntimeError`` if that is not one of
  its outcomes). Returning or mapping ``'preempted'`` services (clears) the request, so a machine
  may map ``'preempted'`` to a clean-up state that then runs normally. A top-level execute()
  also drops a request still pending when it returns.
* programming errors (subclasses of :class:`StateMachineError`: undeclared outcome -> ValueError,
  undeclared userdata key -> KeyError, bad configuration -> RuntimeError) always propagate, even
  through states that declare ``'aborted'``.

A machine's own ``timeout`` bounds the whole machine: its states' ``ctx.remaining()`` /
``ctx.check_timeout()`` include it, and it is checked between its states. Nested, the parent
applies the rules above to it; at top level, the machine resolves it the same way against its own
outcomes. Timeouts and durations are in seconds of the injected clock.
"""
import logging
import math
import threading
import time

__all__ = ["Preempted", "StateTimeout", "StateMachineError", "ValidationError", "OutcomeError",
           "UserDataKeyError", "ConfigError", "State", "CallbackState", "UserData",
           "ExecutionContext", "StateMachine"]


class Preempted(Exception):
    """Raised by ctx.check_preempt() inside a state when preemption was requested."""


class StateTimeout(Exception):
    """Raised by ctx.check_timeout() when the active state's timeout has passed.

    ``state_name`` is the full name of the state (or enclosing machine) whose timeout expired."""

    def __init__(self, state_name, message=""):
        super().__init__(message or "state '%s' timed out" % state_name)
        self.state_name = state_name


class StateMachineError(Exception):
    """Base of the programming errors below; they always propagate (never become 'aborted')."""


class OutcomeError(StateMachineError, ValueError):
    """A state returned an outcome it does not declare."""


class ValidationError(StateMachineError, ValueError):
    """StateMachine.validate() found a bad name, outcome or transition."""


class UserDataKeyError(StateMachineError, KeyError):
    """A state read or wrote a userdata key it does not declare."""

    def __str__(self):
        return str(self.args[0]) if self.args else ""


class ConfigError(StateMachineError, RuntimeError):
    """The machine cannot honour a request: preemption or timeout without a matching outcome,
    or execute() while already running."""


class State:
    """Base class. Subclasses set the class attributes or pass them to __init__, and implement
    execute(userdata, ctx) -> outcome (str)."""
    outcomes = ()        # tuple of outcome names this state may return
    input_keys = ()      # userdata keys it reads
    output_keys = ()     # userdata keys it writes
    timeout = None       # s (of the injected clock), None = no timeout

    def __init__(self, outcomes=None, input_keys=None, output_keys=None, timeout=None):
        # None keeps the class attribute; everything is stored as a tuple on the instance.
        self.outcomes = tuple(self.outcomes if outcomes is None else outcomes)
        self.input_keys = tuple(self.input_keys if input_keys is None else input_keys)
        self.output_keys = tuple(self.output_keys if output_keys is None else output_keys)
        self.timeout = self.timeout if timeout is None else float(timeout)

    def execute(self, userdata, ctx):
        raise NotImplementedError


class CallbackState(State):
    """A state that calls ``fn(userdata, ctx) -> outcome`` (handy for small steps and tests)."""

    def __init__(self, fn, outcomes, input_keys=(), output_keys=(), timeout=None):
        super().__init__(outcomes, input_keys, output_keys, timeout)
        self.fn = fn

    def execute(self, userdata, ctx):
        return self.fn(userdata, ctx)


class UserData:
    """Dict-like blackboard: ud[key], ud.get(key, default), key in ud, ud[key] = v, ud.keys(),
    ud.as_dict(). ``UserData(d)`` copies ``d``."""

    def __init__(self, data=None, **kwargs):
        self._data = dict(data or {}, **kwargs)

    def __getitem__(self, key):
        return self._data[key]

    def __setitem__(self, key, value):
        self._data[key] = value

    def __contains__(self, key):
        return key in self._data

    def get(self, key, default=None):
        return self._data.get(key, default)

    def keys(self):
        return list(self._data.keys())

    def as_dict(self):
        return dict(self._data)

    def _root(self):
        return self

    def __repr__(self):
        return "UserData(%r)" % (self._data,)


class _UserDataView(UserData):
    """What a state sees: the parent blackboard restricted to the state's declared keys."""

    def __init__(self, parent, state_name, input_keys, output_keys):  # noqa: super not called
        self._parent, self._name = parent, state_name
        self._out = frozenset(output_keys)
        self._read = frozenset(input_keys) | self._out

    def _check(self, key, allowed, what, listname):
        if key not in allowed:
            raise UserDataKeyError("state '%s' %s userdata key '%s' not in its %s"
                           % (self._name, what, key, listname))

    def __getitem__(self, key):
        self._check(key, self._read, "reads", "input_keys/output_keys")
        return self._parent[key]

    def __setitem__(self, key, value):
        self._check(key, self._out, "writes", "output_keys")
        self._parent[key] = value

    def __contains__(self, key):
        self._check(key, self._read, "reads", "input_keys/output_keys")
        return key in self._parent

    def get(self, key, default=None):
        self._check(key, self._read, "reads", "input_keys/output_keys")
        return self._parent.get(key, default)

    def keys(self):
        return [k for k in self._parent._root().keys() if k in self._read]

    def as_dict(self):
        root = self._root()
        return {k: root[k] for k in self.keys()}

    def _root(self):
        return self._parent._root()

    def __repr__(self):
        return "UserDataView(%s, %r)" % (self._name, self.as_dict())


class ExecutionContext:
    """Handed to each state's execute by the StateMachine. Attributes: ``state_name`` (full name
    of the active state, e.g. 'GRASP/CLOSE'), ``log`` (the injected logging.Logger-like logger),
    ``timeout`` (s or None), ``start`` (clock time the state started, s)."""

    def __init__(self, state_name, clock=time.monotonic, sleep=time.sleep, logger=None,
                 timeout=None, preempt_flags=(), parent=None):
        self.state_name, self.timeout, self.parent = state_name, timeout, parent
        self._clock, self._sleep = clock, sleep
        self.log = logger or logging.getLogger(__name__)
        self._flags = tuple(preempt_flags)
        self.start = clock()

    def now(self):
        """Time of the injected clock, s."""
        return self._clock()

    def elapsed(self):
        """Seconds since this state started."""
        return self._clock() - self.start

    def _expired_owner(self):
        """The innermost context in the chain (self, parent, ...) whose timeout has passed."""
        c = self
        while c is not None:
            if c.timeout is not None and c.elapsed() >= c.timeout:  # same rule as expired()
                return c
            c = c.parent
        return None

    def remaining(self):
        """Seconds until this state's timeout or an enclosing machine's, whichever is first
        (inf if none)."""
        rem, c = math.inf, self
        while c is not None:
            if c.timeout is not None:
                rem = min(rem, c.timeout - c.elapsed())
            c = c.parent
        return rem

    def expired(self):
        return self.remaining() <= 0.0

    def preempt_requested(self):
        return any(f.is_set() for f in self._flags)

    def _service_preempt(self):
        for f in self._flags:
            f.clear()

    def check_preempt(self):
        """Raise Preempted if preemption was requested."""
        if self.preempt_requested():
            raise Preempted("state '%s' preempted" % self.state_name)

    def check_timeout(self):
        """Raise StateTimeout if this state's (or an enclosing machine's) timeout has passed."""
        owner = self._expired_owner()
        if owner is not None:
            raise StateTimeout(owner.state_name, "state '%s' timed out after %.3g s"
                               % (owner.state_name, owner.timeout))

    def check(self):
        """check_preempt() then check_timeout()."""
        self.check_preempt()
        self.check_timeout()

    def sleep(self, seconds, slice_s=0.05):
        """Sleep ``seconds`` with the injected sleep in slices of at most ``slice_s`` (s), raising
        Preempted as soon as preemption is requested (checked before every slice)."""
        end, slept = self._clock() + seconds, 0.0
        while True:
            self.check_preempt()
            left = min(seconds - slept, end - self._clock())
            if left <= 0.0:
                return
            dt = min(slice_s, left)
            self._sleep(dt)
            slept += dt


class StateMachine(State):
    """A container of named states; itself a State, so machines nest. See the module docstring
    for the outcome, preemption and timeout rules. ``clock`` (s), ``sleep`` and ``logger`` are
    used at top level; nested, the machine uses the outer context's clock, sleep and preemption
    flag (and its own logger only if one was given)."""

    def __init__(self, outcomes, input_keys=(), output_keys=(), clock=time.monotonic,
                 sleep=time.sleep, logger=None, timeout=None):
        super().__init__(outcomes, input_keys, output_keys, timeout)
        self._clock, self._sleep = clock, sleep
        self._own_logger = logger
        self._log = logger or logging.getLogger(__name__)
        self._states = []                    # [(name, state, transitions)] in add order
        self._preempt = threading.Event()
        self._callback = None
        self._active_name = None
        self._active_obj = None
        self._running = False
        self.history = []                    # [(full state name, outcome, seconds)]

    # ---- building -------------------------------------------------------------------------
    def add(self, name, state, transitions):
        """transitions: {state outcome: next state name or one of this machine's outcomes}.
        The first added state is the initial one. Returns self."""
        self._states.append((name, state, dict(transitions)))
        return self

    def set_transition_callback(self, cb):
        """cb(from_state, outcome, to_state, userdata) after every state ends (full names;
        to_state is the container outcome when the machine ends); also once at start with
        (None, None, initial, userdata)."""
        self._callback = cb

    def validate(self):
        """Raise ValueError naming the state/outcome for: an empty machine, a duplicate or
        malformed name, an unmapped or unknown outcome, a target that is neither a state nor a
        container outcome. Nested machines are validated too."""
        if not self._states:
            raise ValidationError("state machine has no states")
        if not self.outcomes:
            raise ValidationError("state machine has no outcomes")
        names = [n for n, _, _ in self._states]
        for name, state, trans in self._states:
            if not isinstance(name, str) or not name or "/" in name:
                raise ValidationError("bad state name %r (non-empty str without '/')" % (name,))
            if names.count(name) > 1:
                raise ValidationError("duplicate state name '%s'" % name)
            if name in self.outcomes:
                raise ValidationError("state name '%s' is also a container outcome" % name)
            if not isinstance(state, State):
                raise ValidationError("state '%s' is not a State (%r)" % (name, state))
            if not state.outcomes:
                raise ValidationError("state '%s' declares no outcomes" % name)
            for outcome in state.outcomes:
                if outcome not in trans:
                    raise ValidationError("state '%s': outcome '%s' has no transition"
                                          % (name, outcome))
            for outcome, target in trans.items():
                if outcome not in state.outcomes:
                    raise ValidationError("state '%s': transition for unknown outcome '%s' "
                                          "(outcomes: %s)"
                                          % (name, outcome, ", ".join(state.outcomes)))
                if target not in names and target not in self.outcomes:
                    raise ValidationError("state '%s': outcome '%s' -> '%s' is neither a state "
                                          "nor an outcome of the machine"
                                          % (name, outcome, target))
            if isinstance(state, StateMachine):
                try:
                    state.validate()
                except ValueError as e:
                    raise ValidationError("in state machine '%s': %s" % (name, e)) from None

    # ---- preemption and introspection -----------------------------------------------------
    def request_preempt(self):
        """Thread-safe: ask the running state (via ctx) and the machine (between states) to stop."""
        self._preempt.set()

    def service_preempt(self):
        """Clear a pending preemption request."""
        self._preempt.clear()

    def preempt_requested(self):
        return self._preempt.is_set()

    @property
    def active_state(self):
        """Full name of the running (innermost) state, or None when not running."""
        obj = self._active_obj
        if isinstance(obj, StateMachine) and obj.active_state is not None:
            return obj.active_state
        return self._active_name

    # ---- running --------------------------------------------------------------------------
    def execute(self, userdata=None, ctx=None):
        """Run from the initial state until a container outcome, which is returned. userdata:
        UserData, dict (used as the backing store, so writes show in it) or None. ctx: the outer
        context when nested, None at top level."""
        if self._running:
            raise ConfigError("state machine is already running")
        self.validate()
        if userdata is None:
            userdata = UserData()
        elif isinstance(userdata, dict):
            ud, ud._data = UserData(), userdata
            userdata = ud
        top = ctx is None
        if top:
            ctx = ExecutionContext("", self._clock, self._sleep, self._log, self.timeout,
                                   (self._preempt,))
        else:   # nested: outer clock/sleep/flags; deadline chain continues through ctx
            ctx = ExecutionContext(ctx.state_name, ctx._clock, ctx._sleep,
                                   self._own_logger or ctx.log, None,
                                   ctx._flags + (self._preempt,), ctx)
        self._running, self.history = True, []
        try:
            return self._run(userdata, ctx, top)
        finally:
            self._running, self._active_name, self._active_obj = False, None, None
            if top:
                self._preempt.clear()   # a request arriving after the last check is dropped

    def _full(self, ctx, name):
        return ctx.state_name + "/" + name if ctx.state_name else name

    def _run(self, userdata, mctx, top):
        states = {n: (s, t) for n, s, t in self._states}
        name = self._states[0][0]
        self._notify(None, None, self._full(mctx, name), userdata)
        while True:
            state, trans = states[name]
            full = self._full(mctx, name)
            self._active_name, self._active_obj = full, state
            sctx = ExecutionContext(full, mctx._clock, mctx._sleep, mctx.log, state.timeout,
                                    mctx._flags, mctx)
            view = _UserDataView(userdata, full, state.input_keys, state.output_keys)
            outcome = self._run_state(state, full, view, sctx)
            dt = sctx.elapsed()
            self.history.append((full, outcome, dt))
            if outcome == "preempted" or mctx.preempt_requested():
                mctx._service_preempt()     # the request is answered by this transition
                declared = outcome == "preempted" and "preempted" in state.outcomes
                target = trans["preempted"] if declared else "preempted"
                if target not in states and target not in self.outcomes:
                    raise ConfigError(
                        "state '%s' ended with a preemption pending but 'preempted' is not an "
                        "outcome of its state machine (outcomes: %s); add it to use preemption"
                        % (full, ", ".join(self.outcomes)))
            else:
                target = trans[outcome]
                owner = mctx._expired_owner()   # this machine's (or an enclosing) timeout
                if owner is not None:
                    msg = "state machine '%s' timed out after %.3g s" % (
                        owner.state_name or "<top>", owner.timeout)
                    mctx.log.warning("%s (in state '%s')", msg, full)
                    if not top:
                        self._notify(full, outcome, None, userdata)
                        raise StateTimeout(owner.state_name, msg)
                    target = self._resolve_timeout(self, msg, userdata, "the state machine")
            shown = self._full(mctx, target) if target in states else target
            mctx.log.info("%s: %s -> %s (%.3f s)", full, outcome, shown, dt)
            self._notify(full, outcome, shown, userdata)
            if target not in states:
                return target
            name = target

    @staticmethod
    def _resolve_timeout(state, msg, userdata, what):
        userdata._root()["error"] = msg
        if "timeout" in state.outcomes:
            return "timeout"
        if "aborted" in state.outcomes:
            return "aborted"
        raise ConfigError("%s (%s declares neither 'timeout' nor 'aborted')" % (msg, what))

    def _run_state(self, state, full, view, sctx):
        """Execute one state and turn what happened into an outcome (rules in module doc)."""
        try:
            outcome = state.execute(view, sctx)
        except StateMachineError:
            raise
        except Preempted:
            return "preempted"
        except StateTimeout as e:
            if e.state_name != full:
                raise               # an enclosing machine's timeout: its parent handles it
            sctx.log.warning("%s", e)
            return self._resolve_timeout(state, str(e), view, "state '%s'" % full)
        except Exception as e:
            if "aborted" not in state.outcomes:
                raise
            sctx.log.error("state '%s' aborted: %s: %s", full, type(e).__name__, e,
                           exc_info=True)
            view._root()["error"] = "%s: %s" % (type(e).__name__, e)
            return "aborted"
        if not isinstance(outcome, str) or outcome not in state.outcomes:
            raise OutcomeError("state '%s' returned outcome %r, not one of its outcomes (%s)"
                             % (full, outcome, ", ".join(state.outcomes)))
        if outcome != "preempted" and state.timeout is not None and sctx.elapsed() >= state.timeout:
            msg = "state '%s' ended after its timeout (%.3g s >= %.3g s)" % (
                full, sctx.elapsed(), state.timeout)
            sctx.log.warning("%s", msg)
            return self._resolve_timeout(state, msg, view, "state '%s'" % full)
        return outcome

    def _notify(self, from_state, outcome, to_state, userdata):
        if self._callback is not None:
            self._callback(from_state, outcome, to_state, userdata)
