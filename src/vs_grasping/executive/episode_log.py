"""Per-episode log of a grasp and its plot in the style of the reference Fig. 6.4 (ROS-free).

Samples (one CSV row each, ``<stem>.csv``):
    t                            s since the episode start (``t0``)
    state                        name of the active state machine state
    eef_x, eef_y, eef_z          m, base_link: believed FK of hand_tool
    target_x, target_y, target_z m, base_link: the servo goal
    servo_error                  m, |h - g| measured by the camera; NaN when not servoing
    q1..q6                       rad, arm joint positions
    qd1..qd6                     rad/s, arm joint velocities
Events (``<stem>_events.csv``): t (s since t0), kind ('state' | 'recovery' | 'result' |
'calibration': the wrist tags' hand against the arm model's at the pregrasp), name, message. Missing values are written as ``nan``.

sample()/event() are thread-safe (a 20 Hz ROS timer may sample while the executive adds events).
Times passed to sample()/event() are on the same clock as ``t0`` (s); they are stored relative.
"""
import csv
import gc
import os
import threading

import numpy as np

from vs_grasping.atomic_file import atomic_write

__all__ = ["EpisodeLog", "SAMPLE_COLUMNS", "EVENT_COLUMNS", "EVENT_KINDS"]

_Q = ["q%d" % i for i in range(1, 7)]
_QD = ["qd%d" % i for i in range(1, 7)]
SAMPLE_COLUMNS = (["t", "state", "eef_x", "eef_y", "eef_z", "target_x", "target_y", "target_z",
                   "servo_error"] + _Q + _QD)
EVENT_COLUMNS = ["t", "kind", "name", "message"]
EVENT_KINDS = ("state", "recovery", "result", "calibration")
SERVO_STATE = "VISUAL_SERVO"

_NAN = float("nan")


def _vec(value, n, what):
    """value (sequence of n numbers or None) -> list of n floats (NaN for None)."""
    if value is None:
        return [_NAN] * n
    out = [float(v) for v in value]
    if len(out) != n:
        raise ValueError("%s must have %d elements, got %d" % (what, n, len(out)))
    return out


class EpisodeLog:
    """Samples and events of one grasp episode; see the module docstring for the columns."""

    def __init__(self, t0: float):
        """t0: clock time of the episode start, s (the clock of every later t)."""
        self.t0 = float(t0)
        self._rows = []
        self._events = []
        self._lock = threading.Lock()

    def __len__(self):
        return len(self._rows)

    def sample(self, t, state, eef=None, target=None, servo_error=_NAN, q=None, qd=None):
        """Add one sample. t: s (clock of t0); eef, target: (x, y, z) in m, base_link; servo_error:
        m (NaN / None when not servoing); q: 6 joint positions, rad; qd: 6 velocities, rad/s.
        None -> NaN columns."""
        row = ([float(t) - self.t0, str(state)] + _vec(eef, 3, "eef") + _vec(target, 3, "target")
               + [_NAN if servo_error is None else float(servo_error)]
               + _vec(q, 6, "q") + _vec(qd, 6, "qd"))
        with self._lock:
            self._rows.append(row)

    def event(self, t, kind, name, message=""):
        """Add an event. t: s (clock of t0); kind: 'state' | 'recovery' | 'result'."""
        if kind not in EVENT_KINDS:
            raise ValueError("event kind %r is not one of %s" % (kind, ", ".join(EVENT_KINDS)))
        with self._lock:
            self._events.append([float(t) - self.t0, kind, str(name), str(message)])

    def events(self):
        """Copy of the events as a list of dicts (t in s since t0)."""
        with self._lock:
            return [dict(zip(EVENT_COLUMNS, e)) for e in self._events]

    def as_arrays(self):
        """The samples as read() returns them: numpy arrays per column, 'state' a list of str."""
        with self._lock:
            rows = list(self._rows)
        return _columns(rows)

    # ---- files ----------------------------------------------------------------------------
    def write(self, directory, stem):
        """Write ``<directory>/<stem>.csv`` and ``<stem>_events.csv`` (creating the directory;
        each file whole or not at all: vs_grasping.atomic_file); return (csv_path,
        events_csv_path)."""
        os.makedirs(directory, exist_ok=True)
        with self._lock:
            rows, events = list(self._rows), list(self._events)
        path = os.path.join(directory, stem + ".csv")
        epath = os.path.join(directory, stem + "_events.csv")
        with atomic_write(path, newline="") as f:
            w = csv.writer(f)
            w.writerow(SAMPLE_COLUMNS)
            for r in rows:
                w.writerow([r[0], r[1]] + [repr(v) for v in r[2:]])
        with atomic_write(epath, newline="") as f:
            w = csv.writer(f)
            w.writerow(EVENT_COLUMNS)
            w.writerows([repr(e[0])] + e[1:] for e in events)
        return path, epath

    @staticmethod
    def read(csv_path):
        """Samples CSV -> dict of numpy float arrays per column, 'state' a list of str."""
        with open(csv_path, newline="") as f:
            r = csv.reader(f)
            header = next(r)
            if header != SAMPLE_COLUMNS:
                raise ValueError("%s: unexpected columns %s" % (csv_path, header))
            rows = [[float(row[0]), row[1]] + [float(v) for v in row[2:]] for row in r if row]
        return _columns(rows)

    @staticmethod
    def read_events(events_csv_path):
        """Events CSV -> list of dicts with keys t (float, s), kind, name, message."""
        with open(events_csv_path, newline="") as f:
            out = list(csv.DictReader(f))
        for e in out:
            e["t"] = float(e["t"])
        return out

    # ---- plot -----------------------------------------------------------------------------
    def plot(self, path, title="", stopping_distance=None, unit="mm"):
        """Write the figure() below as a PNG (creating the directory; whole or not at all) and
        return ``path``."""
        fig = self.figure(title, stopping_distance, unit)
        try:
            directory = os.path.dirname(os.path.abspath(path))
            os.makedirs(directory, exist_ok=True)
            with atomic_write(path, "wb") as f:
                fig.savefig(f, format="png")
        finally:
            # A Figure is a web of reference cycles (axes <-> figure <-> canvas, artists,
            # callbacks): only the cyclic collector frees it, and in a long-running node its
            # oldest generation runs seldom, so every episode's figure (about 1 MB) stayed
            # until then: grasp_manager's RSS rose with every grasp. Collect it now.
            fig.clear()
            del fig
            gc.collect()
        return path

    def figure(self, title="", stopping_distance=None, unit="mm"):
        """A matplotlib Figure like the reference Fig. 6.4: the camera-measured servo
        error against time (s since t0), a red dashed vertical line where servoing starts (the
        first 'state' event named VISUAL_SERVO), ``stopping_distance`` (m) as a horizontal dashed
        line, state bands with labels along the top, recoveries as dotted lines. The believed
        hand-to-target distance |eef - target| (FK) is drawn too; with no servo samples (open-loop
        baseline) it is the only curve, labelled as such. unit: 'mm' or 'm'. Headless: an Agg
        canvas, pyplot is not used."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        if unit not in ("mm", "m"):
            raise ValueError("unit must be 'mm' or 'm', got %r" % (unit,))
        scale = 1000.0 if unit == "mm" else 1.0
        d = self.as_arrays()
        events = self.events()
        t = d["t"]
        fk = np.linalg.norm(np.stack([d["eef_x"] - d["target_x"], d["eef_y"] - d["target_y"],
                                      d["eef_z"] - d["target_z"]], axis=-1), axis=-1) \
            if len(t) else np.zeros(0)
        servo = d["servo_error"]
        have_servo = bool(np.isfinite(servo).any())

        fig = Figure(figsize=(8, 4.5), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        if have_servo:
            ax.plot(t, servo * scale, color="tab:blue", lw=1.8,
                    label="servo error |h - g| (camera)")
            if np.isfinite(fk).any():
                ax.plot(t, fk * scale, color="0.55", lw=1.0, ls="-",
                        label="hand-to-target distance (FK)")
        elif np.isfinite(fk).any():
            ax.plot(t, fk * scale, color="tab:blue", lw=1.8,
                    label="hand-to-target distance |eef - target| (FK, no visual feedback)")
        else:
            ax.text(0.5, 0.5, "no error samples", transform=ax.transAxes, ha="center",
                    va="center", color="0.4")

        servo_start = next((e["t"] for e in events
                            if e["kind"] == "state" and e["name"] == SERVO_STATE), None)
        if servo_start is not None:
            ax.axvline(servo_start, color="red", ls="--", lw=1.2, label="visual servoing starts")
        if stopping_distance is not None:
            ax.axhline(stopping_distance * scale, color="green", ls="--", lw=1.0,
                       label="stopping distance (%.3g %s)" % (stopping_distance * scale, unit))
        for e in events:
            if e["kind"] == "recovery":
                ax.axvline(e["t"], color="tab:orange", ls=":", lw=1.0)
                ax.annotate(e["name"], (e["t"], 0.5), xycoords=("data", "axes fraction"),
                            rotation=90, fontsize=7, color="tab:orange", va="center")

        t_end = max([t[-1] if len(t) else 0.0] + [e["t"] for e in events])
        self._state_bands(ax, events, d, t_end)
        result = [e for e in events if e["kind"] == "result"]
        if result:
            r = result[-1]
            title = (title + "  " if title else "") + "[%s%s]" % (
                r["name"], ": " + r["message"] if r["message"] else "")
        if title:
            ax.set_title(title, fontsize=10, pad=18)
        ax.set_xlabel("time since episode start (s)")
        ax.set_ylabel("error (%s)" % unit)
        shown = [v for v in (servo * scale, fk * scale,
                             np.array([(stopping_distance or 0.0) * scale]))
                 if np.isfinite(v).any()]
        top = max(float(np.nanmax(v)) for v in shown) if shown else 0.0
        ax.set_ylim(0.0, top * 1.15 if top > 0 else 1.0)   # headroom for the state bands
        if t_end > 0:
            ax.set_xlim(0.0, t_end)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        return fig

    @staticmethod
    def _state_bands(ax, events, d, t_end):
        """Alternating shaded bands per state along the top of the axes, with their names. From
        the 'state' events, else from changes of the samples' state column."""
        spans = [(e["t"], e["name"]) for e in events if e["kind"] == "state"]
        if not spans:
            prev = None
            for ti, s in zip(d["t"], d["state"]):
                if s != prev:
                    spans.append((float(ti), s))
                    prev = s
        spans.sort(key=lambda x: x[0])
        for i, (start, name) in enumerate(spans):
            end = spans[i + 1][0] if i + 1 < len(spans) else t_end
            if end <= start and i + 1 < len(spans):
                continue
            ax.axvspan(start, max(end, start), ymin=0.94, ymax=1.0,
                       color=("0.80" if i % 2 else "0.90"), lw=0)
            ax.text((start + max(end, start)) / 2.0, 1.01, name, transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=6, rotation=0, clip_on=False)


def _columns(rows):
    """List of sample rows -> dict of columns (numpy float arrays; 'state' list of str)."""
    out = {}
    for i, name in enumerate(SAMPLE_COLUMNS):
        if name == "state":
            out[name] = [r[i] for r in rows]
        else:
            out[name] = np.array([r[i] for r in rows], dtype=float)
    return out

