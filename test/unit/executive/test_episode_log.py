"""Unit tests of the per-episode log and its Fig. 6.4-style plot (no master)."""
import csv
import math
import threading

import numpy as np
import pytest

from vs_grasping.executive.episode_log import SAMPLE_COLUMNS, EpisodeLog

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def closed_loop_log(t0=1000.0):
    """Pregrasp (no servo error) then servoing that converges to the goal."""
    log = EpisodeLog(t0)
    g = np.array([0.55, 0.05, 0.80])
    h = np.array([0.25, -0.25, 0.60])
    t = t0
    for name, n in (("PLAN_PREGRASP", 10), ("EXECUTE_PREGRASP", 40), ("VISUAL_SERVO", 60),
                    ("CLOSE_GRIPPER", 10)):
        log.event(t, "state", name)
        for _ in range(n):
            if name == "EXECUTE_PREGRASP":
                h = h + (g + [0.0, 0.0, 0.08] - h) * 0.08
            err = float("nan")
            if name == "VISUAL_SERVO":
                h = h + (g - h) * 0.06
                err = float(np.linalg.norm(g - h)) + 0.003
            log.sample(t, name, h, g, err, np.linspace(0, 1, 6), np.full(6, 0.1))
            t += 0.05
    log.event(t, "result", "SUCCESS", "lifted 3 cm")
    return log


def test_write_read_round_trip(tmp_path):
    log = EpisodeLog(10.0)
    log.sample(10.5, "VISUAL_SERVO", eef=(0.1, 0.2, 0.3), target=(0.4, 0.5, 0.6),
               servo_error=0.0123456789, q=[1, 2, 3, 4, 5, 6], qd=[-1, -2, -3, -4, -5, -6])
    log.sample(10.55, "CLOSE_GRIPPER", eef=(0.11, 0.2, 0.3), target=(0.4, 0.5, 0.6),
               servo_error=0.009, q=[1, 2, 3, 4, 5, 6.5], qd=[0] * 6)
    path, epath = log.write(str(tmp_path / "new" / "dir"), "trial_003")
    assert path.endswith("trial_003.csv") and epath.endswith("trial_003_events.csv")
    with open(path, newline="") as f:
        assert next(csv.reader(f)) == SAMPLE_COLUMNS
    d = EpisodeLog.read(path)
    assert set(d) == set(SAMPLE_COLUMNS)
    assert d["state"] == ["VISUAL_SERVO", "CLOSE_GRIPPER"]
    np.testing.assert_allclose(d["t"], [0.5, 0.55], rtol=0, atol=1e-12)
    assert d["servo_error"][0] == 0.0123456789            # exact: written with repr
    np.testing.assert_array_equal(d["eef_x"], [0.1, 0.11])
    np.testing.assert_array_equal(d["target_z"], [0.6, 0.6])
    np.testing.assert_array_equal(d["q6"], [6.0, 6.5])
    np.testing.assert_array_equal(d["qd3"], [-3.0, 0.0])
    assert isinstance(d["t"], np.ndarray) and d["t"].dtype == float
    mem = log.as_arrays()
    for k in SAMPLE_COLUMNS:
        if k != "state":
            np.testing.assert_array_equal(mem[k], d[k])


def test_none_and_missing_give_nan_columns(tmp_path):
    log = EpisodeLog(0.0)
    log.sample(1.0, "SWEEP_HEAD")
    log.sample(2.0, "SWEEP_HEAD", eef=[1, 2, 3], servo_error=None)
    d = EpisodeLog.read(log.write(str(tmp_path), "e")[0])
    for k in SAMPLE_COLUMNS[2:]:
        assert math.isnan(d[k][0]), k
    assert d["eef_z"][1] == 3.0 and math.isnan(d["target_x"][1]) and math.isnan(d["q1"][1])
    assert math.isnan(d["servo_error"][1])


def test_wrong_vector_length_is_rejected():
    log = EpisodeLog(0.0)
    with pytest.raises(ValueError, match="q"):
        log.sample(0.0, "S", q=[0.0] * 9)
    with pytest.raises(ValueError, match="eef"):
        log.sample(0.0, "S", eef=[0.0, 1.0])
    assert len(log) == 0


def test_events_file(tmp_path):
    log = EpisodeLog(100.0)
    log.event(100.0, "state", "SWEEP_HEAD")
    log.event(103.25, "recovery", "NEXT_PREGRASP", 'plan failed, "candidate" 2, retry')
    log.event(110.0, "result", "SUCCESS", "")
    with pytest.raises(ValueError, match="kind"):
        log.event(111.0, "bogus", "X")
    _, epath = log.write(str(tmp_path), "ep")
    with open(epath, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t", "kind", "name", "message"]
    assert len(rows) == 4
    ev = EpisodeLog.read_events(epath)
    assert [(e["t"], e["kind"], e["name"]) for e in ev] == [
        (0.0, "state", "SWEEP_HEAD"), (3.25, "recovery", "NEXT_PREGRASP"),
        (10.0, "result", "SUCCESS")]
    assert ev[1]["message"] == 'plan failed, "candidate" 2, retry'
    assert log.events() == ev


def _png_ok(path, min_bytes=10000):
    with open(path, "rb") as f:
        data = f.read()
    assert data[:8] == PNG_MAGIC
    assert len(data) > min_bytes
    return data


def test_plot_closed_loop_is_png(tmp_path):
    log = closed_loop_log()
    out = str(tmp_path / "plots" / "ep.png")
    assert log.plot(out, title="bottle at (0, 0.1)", stopping_distance=0.01) == out
    data = _png_ok(out)
    log.plot(str(tmp_path / "m.png"), unit="m")
    assert _png_ok(str(tmp_path / "m.png")) != data
    with pytest.raises(ValueError, match="unit"):
        log.plot(str(tmp_path / "x.png"), unit="cm")


def test_plot_open_loop_and_empty(tmp_path):
    log = EpisodeLog(0.0)
    log.event(0.0, "state", "EXECUTE_PREGRASP")
    for i in range(100):
        log.sample(i * 0.05, "EXECUTE_PREGRASP", eef=(0.3 + 0.002 * i, 0.0, 0.7),
                   target=(0.55, 0.0, 0.7), q=[0] * 6, qd=[0] * 6)
    assert not np.isfinite(log.as_arrays()["servo_error"]).any()
    out = log.plot(str(tmp_path / "open.png"), title="open loop", stopping_distance=0.01)
    _png_ok(out)
    # an empty log still produces a (small but valid) figure
    _png_ok(EpisodeLog(0.0).plot(str(tmp_path / "empty.png")), min_bytes=2000)


def test_concurrent_sampling_and_events():
    log = EpisodeLog(0.0)

    def sampler():
        for i in range(2000):
            log.sample(i * 0.05, "VISUAL_SERVO", servo_error=0.01)
    threads = [threading.Thread(target=sampler) for _ in range(2)]
    for th in threads:
        th.start()
    for i in range(500):
        log.event(i * 0.1, "state", "S%d" % i)
    for th in threads:
        th.join()
    assert len(log) == 4000 and len(log.events()) == 500
    assert np.all(log.as_arrays()["servo_error"] == 0.01)


def _labels(fig):
    return fig.axes[0].get_legend_handles_labels()[1]


def test_figure_markers_and_labels():
    log = closed_loop_log(t0=1000.0)
    fig = log.figure(stopping_distance=0.01)
    ax = fig.axes[0]
    labels = _labels(fig)
    assert any("servo error" in s for s in labels)
    assert any("servoing starts" in s for s in labels)
    by_label = dict(zip(labels, ax.get_legend_handles_labels()[0]))
    vline = next(h for s, h in by_label.items() if "servoing starts" in s)
    assert vline.get_xdata()[0] == pytest.approx(50 * 0.05)    # first VISUAL_SERVO event
    hline = next(h for s, h in by_label.items() if "stopping distance" in s)
    assert hline.get_ydata()[0] == pytest.approx(10.0)          # mm
    servo_line = next(h for s, h in by_label.items() if "servo error" in s)
    y = np.asarray(servo_line.get_ydata(), dtype=float)
    assert np.nanmin(y) > 3.0 and np.nanmin(y) < 20.0           # converges towards 3 mm
    texts = [t.get_text() for t in ax.texts]
    assert {"PLAN_PREGRASP", "EXECUTE_PREGRASP", "VISUAL_SERVO", "CLOSE_GRIPPER"} <= set(texts)
    assert "SUCCESS" in ax.get_title()


def test_open_loop_figure_plots_hand_to_target_distance():
    log = EpisodeLog(0.0)
    for i in range(10):
        log.sample(i * 0.1, "EXECUTE_PREGRASP", eef=(0.0, 0.0, 0.0), target=(0.03, 0.04, 0.0))
    fig = log.figure()
    labels = _labels(fig)
    assert len(labels) == 1 and "hand-to-target distance" in labels[0]
    assert not any("servo error" in s for s in labels)
    line = fig.axes[0].get_legend_handles_labels()[0][0]
    np.testing.assert_allclose(line.get_ydata(), 50.0)         # |(0.03, 0.04, 0)| = 50 mm
