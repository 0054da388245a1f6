"""The object_localizer node's ROS-free input handling: the warning when RGB and depth images
arrive but pair into nothing, and the ~sync_slop parameter."""
import pytest

from vs_grasping.params import fill_dataclass
from vs_grasping.perception.object_stream import LocalizerParams, PairWatch


def test_pair_watch_is_quiet_while_pairs_come():
    w = PairWatch(timeout=2.0, slop=0.02)
    for i in range(40):
        t = 0.1 * i
        w.image("rgb", t)
        w.image("depth", t + 0.01)
        w.pair(t)
        assert w.check(t + 0.05) is None


def test_pair_watch_warns_once_per_silence_and_says_why():
    w = PairWatch(timeout=2.0, slop=0.02, names=("/cam/rgb", "/cam/depth"))
    assert w.check(0.0) is None
    assert w.check(1.9) is None
    msg = w.check(2.1)                                   # nothing at all came
    assert "no image on /cam/rgb or /cam/depth" in msg
    assert w.check(5.0) is None                          # once
    w.pair(6.0)                                          # a pair re-arms it
    for i in range(25):                                  # both come, 50 ms apart: no pair
        w.image("rgb", 6.0 + 0.1 * i)
        w.image("depth", 6.05 + 0.1 * i)
    assert w.check(7.9) is None
    msg = w.check(8.1)
    assert "25 images on /cam/rgb and 25 on /cam/depth" in msg
    assert "differ by 0.050 s" in msg and "~sync_slop 0.020 s" in msg
    w.pair(9.0)
    w.image("rgb", 9.5)                                  # depth stopped
    msg = w.check(11.1)
    assert msg.startswith("no image on /cam/depth for 2.0 s, while 1 came on /cam/rgb")


def test_sync_slop_is_read_and_range_checked():
    assert LocalizerParams().validate().sync_slop == 0.02
    assert fill_dataclass(LocalizerParams, {"sync_slop": 0.0}).validate().sync_slop == 0.0
    for bad in (-0.01, 0.6):
        with pytest.raises(ValueError, match="sync_slop"):
            fill_dataclass(LocalizerParams, {"sync_slop": bad}).validate()
