"""Episode logs when the disk says no (executive/grasp_session.py, episode_log.py): an unwritable
log directory or a full disk is one clear error in the log, the grasps still answer (without log
paths), and a log written once is replaced whole or not at all."""
import errno
import logging

import pytest

from test_grasp_states import FakeClock, FakeRobot
from vs_grasping.executive import episode_log
from vs_grasping.executive.episode_log import EpisodeLog
from vs_grasping.executive.grasp_session import GraspSession
from vs_grasping.executive.grasp_states import SUCCESS, GraspConfig


class ListLogger:
    def __init__(self):
        self.records = []

    def _add(self, level, msg, *args):
        self.records.append((level, msg % args if args else msg))

    def debug(self, msg, *args):
        self._add(logging.DEBUG, msg, *args)

    def info(self, msg, *args):
        self._add(logging.INFO, msg, *args)

    def warning(self, msg, *args):
        self._add(logging.WARNING, msg, *args)

    def error(self, msg, *args):
        self._add(logging.ERROR, msg, *args)

    def errors(self):
        return [m for level, m in self.records if level >= logging.ERROR]


def session(log_dir, logger):
    clock = FakeClock()
    return GraspSession(FakeRobot(clock), GraspConfig(), clock=clock.now, sleep=clock.sleep,
                        publish_state=lambda *a: None, log_dir=str(log_dir), logger=logger,
                        wall_clock=clock.now)


def test_an_unwritable_log_dir_is_one_error_and_the_grasps_still_answer(tmp_path):
    blocker = tmp_path / "a_file"          # a file where the folder should be (root ignores
    blocker.write_text("")                 # permission bits, so chmod would not do)
    log_dir = blocker / "episodes"
    log = ListLogger()
    s = session(log_dir, log)
    assert s.check_log_dir() is False      # what grasp_manager does at start
    for _ in range(3):
        r = s.run("bottle")
        assert r["code"] == SUCCESS and (r["log"], r["plot"]) == ("", ""), r["message"]
    errors = log.errors()
    assert len(errors) == 1, errors        # once, not per grasp
    assert str(log_dir) in errors[0] and "cannot be written" in errors[0]
    assert len(errors[0]) < 300


def test_a_full_disk_mid_episode_is_reported_once_and_again_after_a_recovery(tmp_path,
                                                                             monkeypatch):
    log = ListLogger()
    s = session(tmp_path / "episodes", log)
    assert s.check_log_dir() is True and log.errors() == []
    real = episode_log.atomic_write

    def full_disk(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(episode_log, "atomic_write", full_disk)
    assert s.run("bottle")["code"] == SUCCESS
    assert s.run("bottle")["code"] == SUCCESS
    assert len(log.errors()) == 1 and "No space left on device" in log.errors()[0]
    monkeypatch.setattr(episode_log, "atomic_write", real)
    r = s.run("bottle")
    assert r["log"] and r["plot"]          # writable again: logs come back
    monkeypatch.setattr(episode_log, "atomic_write", full_disk)
    s.run("bottle")
    assert len(log.errors()) == 2          # a new failure after a recovery is reported anew


def test_a_failed_rewrite_keeps_the_previous_episode_files(tmp_path, monkeypatch):
    ep = EpisodeLog(0.0)
    ep.sample(0.1, "VISUAL_SERVO", eef=(0, 0, 0), target=(0.01, 0, 0), servo_error=0.01)
    ep.event(0.0, "state", "VISUAL_SERVO")
    csv_path, events_path = ep.write(str(tmp_path), "ep")
    png = ep.plot(str(tmp_path / "ep.png"))
    before = {p: open(p, "rb").read() for p in (csv_path, events_path, png)}
    ep.sample(0.2, "VISUAL_SERVO", servo_error=0.005)

    def broken_fsync(fd):
        raise OSError(errno.EIO, "Input/output error")
    monkeypatch.setattr("vs_grasping.atomic_file.os.fsync", broken_fsync)
    with pytest.raises(OSError):
        ep.write(str(tmp_path), "ep")
    with pytest.raises(OSError):
        ep.plot(png)
    assert {p: open(p, "rb").read() for p in before} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep.csv", "ep.png", "ep_events.csv"]
